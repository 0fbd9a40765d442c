//! The (θ, φ, ψ) code of an orthonormal frame (thesis §4.2.2, Fig. 4.2(d)).
//!
//! * f³ is stored by its polar angles: θ ∈ [0, π] from ẑ ([`AngleQuantizer::Polar`], both poles
//!   exact) and φ ∈ [0, 2π) from x̂ about ẑ.
//! * Let R be the rotation by θ about â = ẑ × f³ / |ẑ × f³| = (−sin φ, cos φ, 0); it takes ẑ to
//!   f³. x̂′ = R x̂ and ŷ′ = R ŷ span the plane normal to f³, and ψ is the counter-clockwise angle
//!   (about f³) from x̂′ to f¹. Written with θ and φ (the printed formula in the thesis drops
//!   the 1/sin²θ of â and a sign):
//!   `x̂′ = (cθ + (1−cθ)s²φ, −(1−cθ)sφcφ, −sθcφ)`, `ŷ′ = (−(1−cθ)sφcφ, cθ + (1−cθ)c²φ, −sθsφ)`.
//!   Because â is written through φ, x̂′ is defined for every code, including the poles: at
//!   θ = 0 it is x̂, at θ = π it is (−cos 2φ, −sin 2φ, 0).
//! * f¹ = cos ψ x̂′ + sin ψ ŷ′ and f² = f³ × f¹ = cos ψ ŷ′ − sin ψ x̂′, so a decoded frame is
//!   always right-handed; only f³ and f¹ are encoded.
//!
//! **ψ covers a half turn.** The axes f¹, f² of a PCA (position, normal ellipse or colour) are
//! only defined up to sign, and (−f¹, −f², f³) is the same right-handed Gaussian frame. ψ is
//! therefore encoded modulo π, which halves the step for the same bits (6 bits: π/64). A
//! decoded frame may thus have f¹ and f² negated with respect to the input; f³ keeps its sign.
//!
//! The encoder measures ψ against the x̂′ of the *quantized* f³, built by the same lookup-table
//! arithmetic as the decoder, so the ψ error is pure quantization error everywhere, also near
//! the south pole where x̂′ turns quickly with φ.

use glam::{DVec3, Vec3};

use crate::angles::{AngleQuantizer, SinCosLut};

/// Bit widths of the three angles of a frame code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameBits {
    pub theta: u8,
    pub phi: u8,
    pub psi: u8,
}

impl FrameBits {
    /// 24-bit code of f_p and f_n: 8-10-6.
    pub const SPATIAL: FrameBits = FrameBits {
        theta: 8,
        phi: 10,
        psi: 6,
    };
    /// 10-bit code of f_c: 4-3-3.
    pub const COLOR: FrameBits = FrameBits {
        theta: 4,
        phi: 3,
        psi: 3,
    };

    pub const fn total(self) -> u32 {
        self.theta as u32 + self.phi as u32 + self.psi as u32
    }
}

/// Quantized angles of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct FrameCode {
    pub theta: u32,
    pub phi: u32,
    pub psi: u32,
}

/// Encoder and lookup-table decoder of one frame bit layout. Build once per model.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameCodec {
    bits: FrameBits,
    theta: SinCosLut,
    phi: SinCosLut,
    psi: SinCosLut,
}

impl FrameCodec {
    pub fn new(bits: FrameBits) -> Self {
        Self {
            bits,
            theta: SinCosLut::new(AngleQuantizer::polar(bits.theta)),
            phi: SinCosLut::new(AngleQuantizer::full_turn(bits.phi)),
            psi: SinCosLut::new(AngleQuantizer::half_turn(bits.psi)),
        }
    }

    pub fn bits(&self) -> FrameBits {
        self.bits
    }

    /// Code of `frame` (f¹, f², f³; f² is not used). Degenerate input (zero or NaN axes) gives
    /// some valid code rather than a panic.
    pub fn encode(&self, frame: &[Vec3; 3]) -> FrameCode {
        let f3 = frame[2].as_dvec3().try_normalize().unwrap_or(DVec3::Z);
        let theta_rad = f3.z.clamp(-1.0, 1.0).acos();
        let phi_rad = f3.y.atan2(f3.x);
        let theta = self.theta.quantizer().encode(theta_rad);
        let phi = self.phi.quantizer().encode(phi_rad);
        let [x_prime, y_prime] = self.tangent_basis(theta, phi).map(|v| v.as_dvec3());
        let f1 = frame[0].as_dvec3();
        let psi_rad = f1.dot(y_prime).atan2(f1.dot(x_prime));
        let psi = self.psi.quantizer().encode(psi_rad);
        FrameCode { theta, phi, psi }
    }

    /// The frame of a code through the lookup tables; bits above each width are ignored.
    #[inline]
    pub fn decode(&self, code: FrameCode) -> [Vec3; 3] {
        let [x_prime, y_prime] = self.tangent_basis(code.theta, code.phi);
        let (s_psi, c_psi) = self.psi.sin_cos(code.psi);
        let f1 = c_psi * x_prime + s_psi * y_prime;
        let f2 = c_psi * y_prime - s_psi * x_prime;
        let (s_t, c_t) = self.theta.sin_cos(code.theta);
        let (s_p, c_p) = self.phi.sin_cos(code.phi);
        let f3 = Vec3::new(c_p * s_t, s_p * s_t, c_t);
        [f1, f2, f3]
    }

    /// f³ alone, equal to `decode(code)[2]` (what culling needs), without f¹ and f².
    #[inline]
    pub fn decode_axis3(&self, code: FrameCode) -> Vec3 {
        let (s_t, c_t) = self.theta.sin_cos(code.theta);
        let (s_p, c_p) = self.phi.sin_cos(code.phi);
        Vec3::new(c_p * s_t, s_p * s_t, c_t)
    }

    /// x̂′ and ŷ′ of the module doc for the quantized f³ `(theta, phi)`.
    #[inline]
    fn tangent_basis(&self, theta: u32, phi: u32) -> [Vec3; 2] {
        let (s_t, c_t) = self.theta.sin_cos(theta);
        let (s_p, c_p) = self.phi.sin_cos(phi);
        let k = 1.0 - c_t;
        let x_prime = Vec3::new(c_t + k * s_p * s_p, -k * s_p * c_p, -s_t * c_p);
        let y_prime = Vec3::new(-k * s_p * c_p, c_t + k * c_p * c_p, -s_t * s_p);
        [x_prime, y_prime]
    }

    /// Packs a code MSB-first as θ | φ | ψ into the low `bits.total()` bits.
    pub fn pack(&self, code: FrameCode) -> u32 {
        let b = self.bits;
        let mask = |v: u32, w: u8| v & ((1u32 << w) - 1);
        (mask(code.theta, b.theta) << (b.phi + b.psi))
            | (mask(code.phi, b.phi) << b.psi)
            | mask(code.psi, b.psi)
    }

    /// Inverse of [`Self::pack`]; every bit pattern is a valid code.
    pub fn unpack(&self, packed: u32) -> FrameCode {
        let b = self.bits;
        let field = |shift: u8, w: u8| (packed >> shift) & ((1u32 << w) - 1);
        FrameCode {
            theta: field(b.phi + b.psi, b.theta),
            phi: field(b.psi, b.phi),
            psi: field(0, b.psi),
        }
    }

    /// Worst-case angle (radians) between an input f³ and its decoded f³, before f32 rounding:
    /// half a θ step plus half a φ step (the geodesic is no longer than the path along the
    /// meridian and then along the latitude, whose length is sin θ·Δφ ≤ Δφ).
    pub fn max_axis3_error_rad(&self) -> f64 {
        self.theta.quantizer().max_error_rad() + self.phi.quantizer().max_error_rad()
    }

    /// Worst-case angle between an input f¹ and ± its decoded f¹, before f32 rounding: moving
    /// f³ by ε tilts the plane f¹ is projected into by at most asin(sin ε) = ε, then ψ adds half
    /// its step.
    pub fn max_axis1_error_rad(&self) -> f64 {
        self.max_axis3_error_rad().min(std::f64::consts::FRAC_PI_2)
            + self.psi.quantizer().max_error_rad()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_right_handed_orthonormal(f: &[Vec3; 3]) {
        for (i, a) in f.iter().enumerate() {
            assert!(
                (a.length() - 1.0).abs() < 1e-5,
                "axis {i} length {}",
                a.length()
            );
        }
        assert!(
            f[0].dot(f[1]).abs() < 1e-5
                && f[0].dot(f[2]).abs() < 1e-5
                && f[1].dot(f[2]).abs() < 1e-5
        );
        assert!((f[0].cross(f[1]) - f[2]).length() < 1e-5);
    }

    #[test]
    fn identity_frame_is_all_zero_code() {
        let codec = FrameCodec::new(FrameBits::SPATIAL);
        let code = codec.encode(&[Vec3::X, Vec3::Y, Vec3::Z]);
        assert_eq!(code, FrameCode::default());
        let f = codec.decode(code);
        assert_eq!(f, [Vec3::X, Vec3::Y, Vec3::Z]);
    }

    #[test]
    fn south_pole_round_trips() {
        let codec = FrameCodec::new(FrameBits::SPATIAL);
        // f³ = −ẑ: â is undefined there, the code still carries f¹ through φ's x̂′.
        let input = [
            Vec3::new(0.6, 0.8, 0.0),
            Vec3::new(0.8, -0.6, 0.0),
            Vec3::NEG_Z,
        ];
        let code = codec.encode(&input);
        assert_eq!(code.theta, 255);
        let f = codec.decode(code);
        assert_right_handed_orthonormal(&f);
        assert!((f[2] - Vec3::NEG_Z).length() < 1e-6);
        let bound = codec.max_axis1_error_rad() as f32 + 1e-5;
        assert!(f[0].dot(input[0]).abs() >= bound.cos(), "f1 {:?}", f[0]);
    }

    #[test]
    fn pack_unpack_round_trip() {
        for bits in [FrameBits::SPATIAL, FrameBits::COLOR] {
            let codec = FrameCodec::new(bits);
            let code = FrameCode {
                theta: (1 << bits.theta) - 2,
                phi: 3,
                psi: (1 << bits.psi) - 1,
            };
            let packed = codec.pack(code);
            assert!(packed < 1 << bits.total());
            assert_eq!(codec.unpack(packed), code);
        }
        let codec = FrameCodec::new(FrameBits::SPATIAL);
        assert_eq!(
            codec.pack(FrameCode {
                theta: 1,
                phi: 2,
                psi: 3
            }),
            (1 << 16) | (2 << 6) | 3
        );
    }

    #[test]
    fn every_spatial_code_decodes_to_a_right_handed_frame() {
        let codec = FrameCodec::new(FrameBits::SPATIAL);
        for theta in (0..256).step_by(5).chain([255]) {
            for phi in (0..1024).step_by(37) {
                for psi in [0, 17, 63] {
                    assert_right_handed_orthonormal(&codec.decode(FrameCode { theta, phi, psi }));
                }
            }
        }
    }
}
