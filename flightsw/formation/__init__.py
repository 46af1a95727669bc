"""Formation flying by differential drag (the formation report)."""
