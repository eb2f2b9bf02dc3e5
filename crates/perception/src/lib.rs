//! perception (being built)
