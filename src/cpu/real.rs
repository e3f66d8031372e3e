//! The scalar and vector types of the CPU reference: one generic code path,
//! instantiated in f32 (to compare with the GPU bit for bit where the
//! arithmetic allows) and in f64 (for converged references).

use std::ops::{Add, Div, Mul, Sub};

/// A floating-point scalar the CPU reference can run in.
pub trait Real: num_traits::Float + std::fmt::Debug + Default + Send + Sync + 'static {
    /// Converts a constant or an f32 input; exact for f32 and f64.
    fn of(x: f32) -> Self;
    /// Converts an integer, as GLSL's `float(i)` (rounding to nearest).
    fn of_int(i: i64) -> Self;
    /// Rounds to f32 for output images.
    fn as_f32(self) -> f32;
    /// Truncates towards zero, as GLSL's `int(x)` (saturating; NaN gives 0).
    fn trunc_i32(self) -> i32;
    /// `exact`'s convergence tolerance on |dp| at this precision
    /// (f32: as in the shader; f64: far tighter, for references).
    const EXACT_TOLERANCE: Self;
}

impl Real for f32 {
    fn of(x: f32) -> Self {
        x
    }
    fn of_int(i: i64) -> Self {
        i as f32
    }
    fn as_f32(self) -> f32 {
        self
    }
    fn trunc_i32(self) -> i32 {
        self as i32
    }
    // The shader's EXACT_TOLERANCE (src/shader.rs writes it from this).
    const EXACT_TOLERANCE: f32 = 1e-6;
}

impl Real for f64 {
    fn of(x: f32) -> Self {
        x as f64
    }
    fn of_int(i: i64) -> Self {
        i as f64
    }
    fn as_f32(self) -> f32 {
        self as f32
    }
    fn trunc_i32(self) -> i32 {
        self as i32
    }
    const EXACT_TOLERANCE: f64 = 1e-12;
}

/// A 3-vector with the operations GLSL's `vec3` has, evaluated in the same
/// order (component-wise, no fused multiply-add).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct V3<R> {
    /// x component.
    pub x: R,
    /// y component.
    pub y: R,
    /// z component.
    pub z: R,
}

impl<R: Real> V3<R> {
    /// A vector from components.
    pub fn new(x: R, y: R, z: R) -> Self {
        V3 { x, y, z }
    }
    /// From an f32 triple (uniform-buffer values).
    pub fn of(v: [f32; 3]) -> Self {
        V3::new(R::of(v[0]), R::of(v[1]), R::of(v[2]))
    }
    /// Component `axis` (0, 1, 2), as GLSL's `v[axis]`.
    pub fn axis(self, axis: usize) -> R {
        match axis {
            0 => self.x,
            1 => self.y,
            _ => self.z,
        }
    }
    /// `dot(a, b)`, summed x + y + z left to right.
    pub fn dot(self, other: Self) -> R {
        self.x * other.x + self.y * other.y + self.z * other.z
    }
}

impl<R: Real> Add for V3<R> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        V3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl<R: Real> Sub for V3<R> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        V3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

/// Component-wise product, as GLSL's `vec3 * vec3`.
impl<R: Real> Mul for V3<R> {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        V3::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }
}

/// Scaling, as GLSL's `vec3 * float` (and `float * vec3`: IEEE products commute).
impl<R: Real> Mul<R> for V3<R> {
    type Output = Self;
    fn mul(self, s: R) -> Self {
        V3::new(self.x * s, self.y * s, self.z * s)
    }
}

/// Division by a scalar, as GLSL's `vec3 / float` (each component divided).
impl<R: Real> Div<R> for V3<R> {
    type Output = Self;
    fn div(self, s: R) -> Self {
        V3::new(self.x / s, self.y / s, self.z / s)
    }
}
