"""Search state: the tree of candidates, its storage and observation arrays, nodes, the
operators, seeding and the search profiles."""
