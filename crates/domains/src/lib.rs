//! domains (being built)
