"""Where every sample is: geodesy (WGS84 to the survey CRS) and sample positions along the line."""
