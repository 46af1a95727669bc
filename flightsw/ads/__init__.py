"""Attitude determination system (ADS): measurement processing, models, determination."""
