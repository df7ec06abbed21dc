"""One module per benchmark section (registry.section); modules starting with `_` hold what
several sections share."""
__all__: list[str] = []
