"""The names of the learned predictor models, in the order the CLI lists them.

Kept free of torch so that the registry, the model files and the CLI can name the models
without loading it.
"""

GP_KINDS = ("kmdkl", "dkl", "gpr")  # the one-step GP models rolled out by Algorithm 1
MODEL_KINDS = GP_KINDS + ("dnn",)
