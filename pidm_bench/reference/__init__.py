"""The paper's published numbers as data (``paper_tables.json``): what the reproduction
report and the verdict compare our results with."""
