"""Every figure, table and the HTML/PDF report: consumes results, imports matplotlib lazily."""
