from mre_graph import Input, Node, Output


class Exposure(Node):
    """Clashes with the built-in Exposure."""

    input = Input("texture")
    output = Output("texture")
