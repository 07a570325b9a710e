//! Push-T success by pseudo-rendered overlap (ManiSkill's test): the goal T and the current T
//! are rasterized on a 64 × 64 grid spanning ±0.15 m in the goal frame; the score is
//! (cells covered by both) / (cells covered by the goal T).

use super::geometry::{tee_contains_local, Pose2};

/// Cells per side of the raster.
pub const RASTER_CELLS: usize = 64;
/// Half extent of the raster in the goal frame (m).
pub const RASTER_HALF_EXTENT: f64 = 0.15;

/// Centre coordinate (m, goal frame) of raster cell `i` along one axis.
fn cell_center(i: usize) -> f64 {
    let cell = 2.0 * RASTER_HALF_EXTENT / RASTER_CELLS as f64;
    -RASTER_HALF_EXTENT + (i as f64 + 0.5) * cell
}

/// A precomputed raster of the goal T (cell centres inside the T at the goal pose).
#[derive(Debug, Clone)]
pub struct OverlapRaster {
    goal_cells: Vec<[f64; 2]>,
}

impl Default for OverlapRaster {
    fn default() -> Self {
        Self::new()
    }
}

impl OverlapRaster {
    /// Rasterizes the goal T (in its own frame).
    pub fn new() -> Self {
        let mut goal_cells = Vec::new();
        for iy in 0..RASTER_CELLS {
            for ix in 0..RASTER_CELLS {
                let p = [cell_center(ix), cell_center(iy)];
                if tee_contains_local(p) {
                    goal_cells.push(p);
                }
            }
        }
        Self { goal_cells }
    }

    /// Number of raster cells covered by the goal T.
    pub fn goal_cell_count(&self) -> usize {
        self.goal_cells.len()
    }

    /// Overlap in `[0, 1]` of a T at `tee` with the goal T at `goal` (world poses).
    pub fn overlap(&self, tee: &Pose2, goal: &Pose2) -> f64 {
        // The T's pose in the goal frame; a goal cell is covered by the T when its centre,
        // mapped into the T frame, lies inside the T.
        let rel = tee.relative_to(goal);
        let hits = self
            .goal_cells
            .iter()
            .filter(|&&p| tee_contains_local(rel.to_local(p)))
            .count();
        hits as f64 / self.goal_cells.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_raster_area_matches_the_tee() {
        let r = OverlapRaster::new();
        let cell = 0.3 / 64.0;
        let area = r.goal_cell_count() as f64 * cell * cell;
        // Cells are 4.7 mm wide and the T edges fall between cell centres: ~7% of the area is lost.
        assert!(
            (area - super::super::geometry::TEE_AREA).abs() / 0.0175 < 0.1,
            "area {area}"
        );
    }
}
