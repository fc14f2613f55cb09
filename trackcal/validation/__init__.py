"""Agreement of a processed profile with a trolley survey: figures only, no formatting or plotting."""
