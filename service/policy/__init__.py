"""The gnPN policy: the only package that imports torch.

features (graph batch from normalized graphs) -> network (GraphSAGE encoder + cross-attention
decoder) -> decoding (greedy / sampled allocations) -> checkpoint (safetensors + JSON card).
"""
