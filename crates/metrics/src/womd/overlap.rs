//! Whether two oriented boxes overlap (intersection area > 0).

/// A box in the plane: centre, length along the heading, width across it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// Centre x (m).
    pub x: f32,
    /// Centre y (m).
    pub y: f32,
    /// Length along the heading (m).
    pub length: f32,
    /// Width (m).
    pub width: f32,
    /// Heading (rad).
    pub heading: f32,
}

impl OrientedBox {
    fn corners(&self) -> [[f32; 2]; 4] {
        let (s, c) = self.heading.sin_cos();
        let (hl, hw) = (self.length / 2.0, self.width / 2.0);
        [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)].map(|(a, b)| [self.x + a * c - b * s, self.y + a * s + b * c])
    }

    /// Half the diagonal, enlarged by 1e-5 of itself: the radius of a circle that holds
    /// the box whatever float32 rounds (the rejection below may then only pass pairs the
    /// exact test rejects, never reject one it passes). `sqrt` of the sum of squares
    /// rather than `hypot`: sizes are metres, far from overflow, and this one call per
    /// obstacle, step and agent was about 3 % of the metrics' time on real scenes as
    /// `hypotf`.
    fn reach(&self) -> f32 {
        0.5 * (self.length * self.length + self.width * self.width).sqrt() * (1.0 + 1e-5)
    }
}

/// True when the boxes' interiors intersect. Boxes that only touch do not overlap.
///
/// Separating-axis test on the four edge normals (for convex polygons, interiors are
/// disjoint exactly when one of them separates), after a bounding-circle rejection.
pub fn boxes_overlap(a: &OrientedBox, b: &OrientedBox) -> bool {
    let reach = a.reach() + b.reach();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    if dx * dx + dy * dy >= reach * reach {
        return false;
    }
    let (ca, cb) = (a.corners(), b.corners());
    for heading in [a.heading, b.heading] {
        let (s, c) = heading.sin_cos();
        for axis in [[c, s], [-s, c]] {
            let project = |corners: &[[f32; 2]; 4]| {
                corners.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
                    let v = p[0] * axis[0] + p[1] * axis[1];
                    (lo.min(v), hi.max(v))
                })
            };
            let ((a_lo, a_hi), (b_lo, b_hi)) = (project(&ca), project(&cb));
            if a_hi <= b_lo || b_hi <= a_lo {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car(x: f32, y: f32, heading: f32) -> OrientedBox {
        OrientedBox { x, y, length: 4.0, width: 2.0, heading }
    }

    #[test]
    fn overlap_by_hand() {
        assert!(boxes_overlap(&car(0.0, 0.0, 0.0), &car(3.9, 0.0, 0.0)));
        // Touching end to end (gap 0) is not an overlap; 1 cm apart is not either.
        assert!(!boxes_overlap(&car(0.0, 0.0, 0.0), &car(4.0, 0.0, 0.0)));
        assert!(!boxes_overlap(&car(0.0, 0.0, 0.0), &car(0.0, 2.01, 0.0)));
        // A car rotated 45 degrees whose corner pokes 0.1 m into the other's side.
        let corner_reach = 0.5 * 4f32.hypot(2.0) * (45f32.to_radians() + 2f32.atan2(4.0)).sin();
        let b = car(0.0, 1.0 + corner_reach - 0.1, std::f32::consts::FRAC_PI_4);
        assert!(boxes_overlap(&car(0.0, 0.0, 0.0), &b));
        let b = car(0.0, 1.0 + corner_reach + 0.1, std::f32::consts::FRAC_PI_4);
        assert!(!boxes_overlap(&car(0.0, 0.0, 0.0), &b));
        // Crossed at right angles through the same centre.
        assert!(boxes_overlap(&car(5.0, 5.0, 0.0), &car(5.0, 5.0, std::f32::consts::FRAC_PI_2)));
    }
}
