"""Configuration: the nodes' parameter schema (:mod:`.node_params`)."""
