//! The float type the controller runs in: [`Real`], the solver crate's (`dense-qp`), so
//! that the controller and its QP are instantiated with one type, and the angle helper.

pub use dense_qp::Real;

/// Wraps an angle to (-pi, pi].
#[inline]
pub fn wrap_angle<T: Real>(a: T) -> T {
    let two_pi = T::two_pi();
    let mut w = a - two_pi * ((a + T::pi()) / two_pi).floor();
    // floor puts the result in [-pi, pi); map -pi to +pi for a half-open (-pi, pi].
    if w <= -T::pi() {
        w += two_pi;
    }
    w
}
