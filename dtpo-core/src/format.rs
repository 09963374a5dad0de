//! tree.json format 1 (placeholder while written)
