//! Mutual gravity between the particles of an effect (being written).
