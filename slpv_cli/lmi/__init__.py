"""lmi stage."""
