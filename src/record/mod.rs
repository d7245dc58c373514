//! IO shell: MCAP writer and reader.
