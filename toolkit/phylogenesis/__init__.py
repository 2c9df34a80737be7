"""Virtual phylogenesis: lineages, categories, feature distributions and similarity."""
