"""A third-party node used by the tests: Invert, with its own shader in this folder."""
from mre_graph import Input, Node, Output

MRE_API = "2"


class Invert(Node):
    """1 - colour (alpha kept)."""

    category = "Filter"
    input = Input("texture")
    output = Output("texture")

    def declare(self, env, input, **pins):
        return {"output": env.like(input)}  # the input's size and format

    def evaluate(self, ctx, input):
        out = ctx.texture(input.size, input.format, input.encoding)
        ctx.run_pass("invert.glsl", out, inputs={"src": input})
        return out
