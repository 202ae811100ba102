"""The shot (paper §5): a base DLOA with an ordered stack of refinement layers."""
