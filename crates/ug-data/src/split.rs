//! The deterministic 8:1:1 train/validation/test split by file.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Which part of the corpus a take belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training.
    Train,
    /// Validation.
    Val,
    /// Test.
    Test,
}

/// Splits the takes of one skeleton 8:1:1 by file. Takes are ranked by the SHA-256 of their
/// name (a fixed pseudo-random order that does not depend on file order or the machine); the
/// first ⌊n/10 + 1/2⌋ go to validation, the next as many to test, the rest to training. Fewer
/// than five takes all go to training.
pub fn assign_splits(names: &[String]) -> Vec<Split> {
    let n = names.len();
    let held_out = (n as f64 / 10.0 + 0.5).floor() as usize;
    let mut order: Vec<(Vec<u8>, usize)> =
        names.iter().enumerate().map(|(i, name)| (Sha256::digest(name.as_bytes()).to_vec(), i)).collect();
    order.sort();
    let mut out = vec![Split::Train; n];
    for (rank, (_, i)) in order.into_iter().enumerate() {
        if rank < held_out {
            out[i] = Split::Val;
        } else if rank < 2 * held_out {
            out[i] = Split::Test;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(s: &[Split], which: Split) -> usize {
        s.iter().filter(|x| **x == which).count()
    }

    #[test]
    fn proportions_and_determinism() {
        let names: Vec<String> = (0..20).map(|i| format!("take_{i:03}")).collect();
        let s = assign_splits(&names);
        assert_eq!((count(&s, Split::Train), count(&s, Split::Val), count(&s, Split::Test)), (16, 2, 2));
        let mut reversed = names.clone();
        reversed.reverse();
        let r = assign_splits(&reversed);
        for (i, name) in names.iter().enumerate() {
            let j = reversed.iter().position(|x| x == name).unwrap();
            assert_eq!(s[i], r[j], "the split of a take does not depend on file order");
        }
        assert_eq!(assign_splits(&names[..4]), vec![Split::Train; 4]);
        assert_eq!(count(&assign_splits(&names[..10]), Split::Val), 1);
    }
}
