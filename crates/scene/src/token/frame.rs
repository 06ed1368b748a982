//! A target agent's frame at the current step.

use serde::{Deserialize, Serialize};

/// Origin and heading of an agent-centric frame in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// World x of the origin (m).
    pub x: f64,
    /// World y of the origin (m).
    pub y: f64,
    /// World z of the origin (m).
    pub z: f64,
    /// World heading of the frame's x-axis (rad).
    pub heading: f64,
}

impl Frame {
    /// World point to frame coordinates.
    #[inline]
    pub fn to_local(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy) = (x - self.x, y - self.y);
        (c * dx + s * dy, -s * dx + c * dy)
    }

    /// World vector (velocity, direction) to frame coordinates.
    #[inline]
    pub fn rotate_to_local(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.heading.sin_cos();
        (c * x + s * y, -s * x + c * y)
    }

    /// Frame point back to world coordinates.
    #[inline]
    pub fn to_world(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.heading.sin_cos();
        (self.x + c * x - s * y, self.y + s * x + c * y)
    }
}

/// A frame with its rotation precomputed, for inner loops.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FastFrame {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub sin: f64,
    pub cos: f64,
    pub heading: f64,
}

impl From<Frame> for FastFrame {
    fn from(f: Frame) -> Self {
        let (sin, cos) = f.heading.sin_cos();
        Self { x: f.x, y: f.y, z: f.z, sin, cos, heading: f.heading }
    }
}

impl FastFrame {
    #[inline]
    pub fn point(&self, x: f64, y: f64) -> (f32, f32) {
        let (dx, dy) = (x - self.x, y - self.y);
        ((self.cos * dx + self.sin * dy) as f32, (-self.sin * dx + self.cos * dy) as f32)
    }

    #[inline]
    pub fn vector(&self, x: f64, y: f64) -> (f32, f32) {
        ((self.cos * x + self.sin * y) as f32, (-self.sin * x + self.cos * y) as f32)
    }
}
