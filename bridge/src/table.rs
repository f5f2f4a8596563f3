//! Checks and helpers on `continuum::ShapeTable` shared by the modules.

use continuum::ShapeTable;

use crate::BridgeError;

/// Number of evaluation points of a table, after checking its row structure and particle indices
/// (< `n_particles`).
pub(crate) fn check_table(table: &ShapeTable, n_particles: usize) -> Result<usize, BridgeError> {
    let invalid = |reason: String| {
        Err(BridgeError::Invalid {
            what: "shape table",
            reason,
        })
    };
    if table.offsets.is_empty() || table.offsets[0] != 0 {
        return invalid("offsets must start with 0".into());
    }
    if table.offsets.windows(2).any(|w| w[1] < w[0]) {
        return invalid("offsets must not decrease".into());
    }
    let nnz = *table.offsets.last().unwrap_or(&0);
    if table.index.len() != nnz || table.value.len() != nnz {
        return invalid(format!(
            "{} entries in offsets, {} indices, {} values",
            nnz,
            table.index.len(),
            table.value.len()
        ));
    }
    if let Some(&p) = table.index.iter().find(|&&p| p as usize >= n_particles) {
        return Err(BridgeError::ParticleOutOfRange {
            particle: p,
            n_particles,
        });
    }
    if let Some(i) = table.value.iter().position(|v| !v.is_finite()) {
        return invalid(format!("value {i} is not finite"));
    }
    Ok(table.offsets.len() - 1)
}

/// Largest particle index + 1 found in the table.
pub(crate) fn particle_count(table: &ShapeTable) -> usize {
    table
        .index
        .iter()
        .map(|&p| p as usize + 1)
        .max()
        .unwrap_or(0)
}

pub(crate) fn check_len(
    what: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), BridgeError> {
    if expected == got {
        Ok(())
    } else {
        Err(BridgeError::LengthMismatch {
            what,
            expected,
            got,
        })
    }
}

/// 1D hat-function (linear finite-element) shape table at `points`, particles at 0, h, 2h, … (n of them);
/// a partition of unity with linear completeness, for tests.
#[cfg(test)]
pub(crate) fn hat_table(points: &[f64], h: f64, n: usize) -> ShapeTable {
    let mut t = ShapeTable {
        dim: 1,
        offsets: vec![0],
        ..Default::default()
    };
    for &x in points {
        let i = (x / h).floor() as i64;
        for (p, w) in [(i, 1.0 - (x / h - i as f64)), (i + 1, x / h - i as f64)] {
            if p >= 0 && (p as usize) < n && w > 0.0 {
                t.index.push(p as u32);
                t.value.push(w);
            }
        }
        t.offsets.push(t.index.len());
    }
    t
}
