"""From trained policies to one subset: candidates, the RF-verified polish, held-out scores."""
