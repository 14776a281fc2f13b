"""ident stage."""
