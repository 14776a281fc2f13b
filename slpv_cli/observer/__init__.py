"""observer stage."""
