from mre_graph import Node

def oops(:
    pass
