//! The scratch crate of `make package-check` (tools/package_check.sh): it
//! depends on the *packaged* d3fields-core, d3fields-mppi and sim-rapier (the
//! unpacked `.crate` files, by path) and runs one doctest example of each,
//! so a file missing from a package or a dependency that only resolves
//! inside the workspace fails here.

use d3fields_core::{Camera, DescriptorMap, Field, FieldParams, InstanceMasks, Intrinsics, View};
use nalgebra::Matrix4;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // d3fields-core, `Field::new`'s doctest: a camera at the origin looking
    // along +z at a wall 1 m away.
    let k = Intrinsics::new(4.0, 4.0, 1.5, 1.5, 4, 4)?;
    let view = View::new(
        Camera::new(k, Matrix4::identity())?,
        vec![1.0; 16],
        DescriptorMap::new(1, 1, 2, vec![0.5, -0.5])?,
        InstanceMasks::labels(vec![1; 16], 2)?,
    )?;
    let field = Field::new(vec![view], FieldParams::default())?;
    let g = field.geometry(&[[0.0, 0.0, 0.99]])?;
    if !(g.valid[0] && (g.d[0] - 0.01).abs() < 1e-5) {
        return Err(format!("d3fields-core: expected d = 0.01 m (valid), got {} (valid {})", g.d[0], g.valid[0]).into());
    }
    println!("d3fields-core: d = {:.6} m at 1 cm in front of the wall (SIMD: {:?})", g.d[0], field.simd());

    // d3fields-mppi, `PropNet::with_simd`'s doctest.
    let net = d3fields_mppi::PropNet::new(d3fields_mppi::NetworkConfig { hidden: 8, ..Default::default() }, 0)?
        .with_simd(d3fields_mppi::SimdLevel::Scalar);
    if net.simd() != d3fields_mppi::SimdLevel::Scalar {
        return Err("d3fields-mppi: with_simd(Scalar) was not kept".into());
    }
    println!("d3fields-mppi: a PropNet at {:?}", net.simd());

    // sim-rapier: the Gen3 URDF embedded from the package's assets/.
    let model = sim_rapier::RobotModel::gen3()?;
    if model.dof() != 7 {
        return Err(format!("sim-rapier: the packaged Gen3 URDF has {} joints, not 7", model.dof()).into());
    }
    println!("sim-rapier: the packaged Gen3 URDF has {} actuated joints", model.dof());
    Ok(())
}
