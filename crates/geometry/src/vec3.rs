//! The 3-vector of the workspace: directions on the sphere ([`Dir`](crate::Dir) is a
//! `Vec3<f64>`), points, rig axes, and the `f32` rays and colours of the synthetic rooms.
//!
//! Each operation is written once, component by component in `x, y, z` order (`dot` is
//! `x·x′ + y·y′ + z·z′`, summed left to right), so code moved onto it from plain arrays keeps
//! its numbers to the bit.

use std::ops::{Add, AddAssign, Div, Index, IndexMut, Mul, Neg, Sub};

/// The scalars a [`Vec3`] holds: `f32` and `f64`.
pub trait Scalar:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// `0`.
    const ZERO: Self;
    /// The square root.
    fn sqrt(self) -> Self;
}

impl Scalar for f32 {
    const ZERO: Self = 0.0;
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
}

impl Scalar for f64 {
    const ZERO: Self = 0.0;
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
}

/// A 3-vector; component `k` is also `v[k]` (`0` = x, `1` = y, `2` = z).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3<T> {
    /// First component (in the sphere's frame: right).
    pub x: T,
    /// Second component (up).
    pub y: T,
    /// Third component (front).
    pub z: T,
}

impl<T: Scalar> Vec3<T> {
    /// The zero vector.
    pub const ZERO: Self = Self::splat(T::ZERO);

    /// `(x, y, z)`.
    pub const fn new(x: T, y: T, z: T) -> Self {
        Self { x, y, z }
    }

    /// `(v, v, v)`.
    pub const fn splat(v: T) -> Self {
        Self::new(v, v, v)
    }

    /// The scalar product `x·x′ + y·y′ + z·z′`.
    pub fn dot(self, o: Self) -> T {
        self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// The vector product `self × o`.
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }

    /// The Euclidean length `sqrt(v·v)`.
    pub fn norm(self) -> T {
        self.dot(self).sqrt()
    }

    /// This vector divided by its length (NaN components for the zero vector).
    pub fn normalized(self) -> Self {
        self / self.norm()
    }

    /// `f` applied to each component.
    pub fn map<U>(self, f: impl Fn(T) -> U) -> Vec3<U> {
        Vec3 {
            x: f(self.x),
            y: f(self.y),
            z: f(self.z),
        }
    }

    /// The components multiplied one by one.
    pub fn mul_elem(self, o: Self) -> Self {
        Self::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }

    /// `Σ basis[k] · self[k]`: this vector's coordinates in `basis` turned into the frame the
    /// basis vectors are written in.
    pub fn in_basis(self, basis: &[Self; 3]) -> Self {
        basis[0] * self.x + basis[1] * self.y + basis[2] * self.z
    }
}

impl<T> From<[T; 3]> for Vec3<T> {
    fn from([x, y, z]: [T; 3]) -> Self {
        Self { x, y, z }
    }
}

impl<T> From<Vec3<T>> for [T; 3] {
    fn from(v: Vec3<T>) -> Self {
        [v.x, v.y, v.z]
    }
}

impl<T> Index<usize> for Vec3<T> {
    type Output = T;
    fn index(&self, k: usize) -> &T {
        match k {
            0 => &self.x,
            1 => &self.y,
            2 => &self.z,
            _ => panic!("a 3-vector has components 0, 1, 2, not {k}"),
        }
    }
}

impl<T> IndexMut<usize> for Vec3<T> {
    fn index_mut(&mut self, k: usize) -> &mut T {
        match k {
            0 => &mut self.x,
            1 => &mut self.y,
            2 => &mut self.z,
            _ => panic!("a 3-vector has components 0, 1, 2, not {k}"),
        }
    }
}

impl<T: Scalar> Add for Vec3<T> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl<T: Scalar> AddAssign for Vec3<T> {
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<T: Scalar> Sub for Vec3<T> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl<T: Scalar> Neg for Vec3<T> {
    type Output = Self;
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}

impl<T: Scalar> Mul<T> for Vec3<T> {
    type Output = Self;
    fn mul(self, s: T) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
}

impl<T: Scalar> Div<T> for Vec3<T> {
    type Output = Self;
    fn div(self, s: T) -> Self {
        Self::new(self.x / s, self.y / s, self.z / s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    type V = Vec3<f64>;

    #[test]
    fn products_by_hand() {
        let a = V::new(1.0, 2.0, 3.0);
        let b = V::new(4.0, -5.0, 6.0);
        // 4 − 10 + 18.
        assert_eq!(a.dot(b), 12.0);
        // (2·6 − 3·(−5), 3·4 − 1·6, 1·(−5) − 2·4).
        assert_eq!(a.cross(b), V::new(27.0, 6.0, -13.0));
        // The right-hand rule on the axes, and a × a = 0.
        let (x, y, z) = (
            V::new(1.0, 0.0, 0.0),
            V::new(0.0, 1.0, 0.0),
            V::new(0.0, 0.0, 1.0),
        );
        assert_eq!(x.cross(y), z);
        assert_eq!(y.cross(z), x);
        assert_eq!(z.cross(x), y);
        assert_eq!(a.cross(a), V::ZERO);
        assert_eq!(a.mul_elem(b), V::new(4.0, -10.0, 18.0));
    }

    #[test]
    fn lengths_by_hand() {
        // A 2-3-6 right triangle's diagonal: sqrt(4 + 9 + 36) = 7.
        let v = Vec3::<f32>::new(2.0, -3.0, 6.0);
        assert_eq!(v.norm(), 7.0);
        assert_eq!(v.normalized(), Vec3::new(2.0 / 7.0, -3.0 / 7.0, 6.0 / 7.0));
        assert!(V::ZERO.normalized().x.is_nan());
    }

    #[test]
    fn arithmetic_indexing_and_conversions() {
        let a = V::new(1.0, 2.0, 3.0);
        let b = V::splat(0.5);
        assert_eq!(a + b, V::new(1.5, 2.5, 3.5));
        assert_eq!(a - b, V::new(0.5, 1.5, 2.5));
        assert_eq!(-a, V::new(-1.0, -2.0, -3.0));
        assert_eq!(a * 2.0, V::new(2.0, 4.0, 6.0));
        assert_eq!(a / 4.0, V::new(0.25, 0.5, 0.75));
        let mut c = a;
        c += b;
        c[2] = 9.0;
        assert_eq!((c[0], c[1], c[2]), (1.5, 2.5, 9.0));
        assert_eq!(<[f64; 3]>::from(a), [1.0, 2.0, 3.0]);
        assert_eq!(V::from([1.0, 2.0, 3.0]), a);
        assert_eq!(a.map(|v| v as f32 * 10.0), Vec3::new(10.0f32, 20.0, 30.0));
    }

    #[test]
    #[should_panic(expected = "components 0, 1, 2, not 3")]
    fn index_out_of_range_panics() {
        let _ = V::ZERO[3];
    }

    #[test]
    fn coordinates_in_a_basis() {
        // The basis turned 90° about z: x′ = y, y′ = −x, z′ = z; (1, 2, 3) in it is
        // 1·(0, 1, 0) + 2·(−1, 0, 0) + 3·(0, 0, 1) = (−2, 1, 3).
        let basis = [
            V::new(0.0, 1.0, 0.0),
            V::new(-1.0, 0.0, 0.0),
            V::new(0.0, 0.0, 1.0),
        ];
        assert_eq!(
            V::new(1.0, 2.0, 3.0).in_basis(&basis),
            V::new(-2.0, 1.0, 3.0)
        );
    }
}
