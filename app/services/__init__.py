"""Application services: validate, call hipmodel, build results, store."""
