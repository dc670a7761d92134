//! The Saltelli design (`[sampling] method = "saltelli"`): which block of the design plant k
//! belongs to, and the `design`/`base` tags of its `plants.csv` row.
//!
//! With d sampled scalars and a base of N points, the design has the matrices A, B (N × d
//! each) and the d matrices AB_i (A with column i taken from B): N·(d + 2) plants. They are
//! laid out base-major, so that every prefix of whole groups is itself a Saltelli design:
//!
//! ```text
//! plant k  →  base j = ⌊k / (d + 2)⌋,  block b = k mod (d + 2)
//!             b = 0: A_j,  b = 1: B_j,  b = 2 + i: AB_i,j
//! ```
//!
//! Row j of A and of B are the first and the last d coordinates of point j of a
//! 2d-dimensional Owen-scrambled Sobol sequence ([`super::sampling`]), so A is, coordinate for
//! coordinate, the `sobol` campaign of the same seed. Plant k depends on (seed, k) only.
//!
//! A leaf of [`crate::campaign`]: the sampler, the rows and the estimators use it.

/// The block of the Saltelli design a plant belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Block {
    /// Matrix A.
    A,
    /// Matrix B.
    B,
    /// Matrix AB_i: A with column i from B (i counts the sampled scalars from 0).
    AB(usize),
}

/// Plants per base point: d + 2.
pub fn group(dims: usize) -> usize {
    dims + 2
}

/// Plant `k` of a design over `dims` scalars: its base index j and its block.
pub fn locate(k: usize, dims: usize) -> (usize, Block) {
    let g = group(dims);
    let (j, b) = (k / g, k % g);
    let block = match b {
        0 => Block::A,
        1 => Block::B,
        i => Block::AB(i - 2),
    };
    (j, block)
}

/// The plant of base point `j` in `block`.
pub fn plant_of(j: usize, block: Block, dims: usize) -> usize {
    let b = match block {
        Block::A => 0,
        Block::B => 1,
        Block::AB(i) => 2 + i,
    };
    j * group(dims) + b
}

/// Which coordinate of the 2d-dimensional base point gives coordinate `dim` of a plant in
/// `block`: `dim` for A (and for AB_i except at i), `dims + dim` for B (and AB_i at i).
pub fn source_dim(block: Block, dim: usize, dims: usize) -> usize {
    match block {
        Block::A => dim,
        Block::B => dims + dim,
        Block::AB(i) if i == dim => dims + dim,
        Block::AB(_) => dim,
    }
}

/// The `design` tag of `plants.csv`: `A`, `B` or `AB:<parameter column>`.
pub fn tag(block: Block, columns: &[String]) -> String {
    match block {
        Block::A => "A".into(),
        Block::B => "B".into(),
        Block::AB(i) => format!("AB:{}", columns[i]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plants_and_blocks_are_a_bijection() {
        let d = 3;
        let cols: Vec<String> = ["x", "y", "z"].map(String::from).to_vec();
        for k in 0..50 {
            let (j, b) = locate(k, d);
            assert_eq!(plant_of(j, b, d), k, "plant {k} → ({j}, {b:?})");
        }
        assert_eq!(locate(0, d), (0, Block::A));
        assert_eq!(locate(1, d), (0, Block::B));
        assert_eq!(locate(4, d), (0, Block::AB(2)));
        assert_eq!(locate(5, d), (1, Block::A));
        assert_eq!(tag(Block::AB(1), &cols), "AB:y");
        assert_eq!(source_dim(Block::AB(1), 1, d), 4);
        assert_eq!(source_dim(Block::AB(1), 0, d), 0);
        assert_eq!(source_dim(Block::B, 2, d), 5);
    }
}
