use sim_rapier::{GEN3_URDF, RobotModel, SimError};

#[test]
fn gen3_urdf_has_seven_z_axis_joints_and_published_limits() {
    let model = RobotModel::gen3().unwrap();
    assert_eq!(model.dof(), 7);
    for joint in model.actuated_joints() {
        assert_eq!(joint.axis.into_inner(), nalgebra::Vector3::z());
    }
    let limits = model.joint_limits_rad();
    assert_eq!(limits[1], (-2.24, 2.24));
    assert_eq!(limits[3], (-2.57, 2.57));
    assert_eq!(limits[5], (-2.09, 2.09));
    assert!(limits[0].0.is_infinite());
    assert_eq!(model.effort_limits_nm(), vec![39.0, 39.0, 39.0, 39.0, 9.0, 9.0, 9.0]);
    let masses: Vec<f64> = model.urdf().links.iter().take(8).map(|l| l.inertial.mass.value).collect();
    assert_eq!(masses, vec![1.697, 1.3773, 1.1636, 1.1636, 0.9302, 0.6781, 0.6781, 0.364]);
}

#[test]
fn unparsable_xml_is_an_error() {
    let err = RobotModel::from_urdf_str("<robot name='x'><link name='a'>", "a", "a").unwrap_err();
    assert!(matches!(err, SimError::UrdfParse(_)), "{err:?}");
}

/// XML that urdf-rs's own parser (RustyXML) accepts and then panics on
/// while re-serialising it (found by fuzzing: an attribute named
/// `:velocity` under `xmlns="1"`) is refused by the strict parse first; so
/// is an unbound namespace prefix. A URDF with a bound prefix, as xacro
/// leaves them, still loads.
#[test]
fn malformed_xml_that_panicked_urdf_rs_is_an_error() {
    let crash = "=robot name=\"rnk >\n<joit lower=\"-1\" xmlns=\"1\" effort=\"1\":velocity=\"1\"/></joint></robot>";
    let unbound = "<robot name='r'><link name='a' x:y='1'/></robot>";
    for xml in [crash, unbound] {
        let err = RobotModel::from_urdf_str(xml, "a", "a").unwrap_err();
        assert!(err.to_string().contains("not well-formed XML"), "{err}");
    }
    let xacro = GEN3_URDF.replacen("<robot ", "<robot xmlns:xacro=\"http://www.ros.org/wiki/xacro\" ", 1);
    assert_ne!(xacro, GEN3_URDF);
    assert_eq!(RobotModel::from_urdf_str(&xacro, "base_link", "pusher_link").unwrap().dof(), 7);
}

#[test]
fn unknown_joint_type_is_an_error() {
    let xml = GEN3_URDF.replacen("type=\"continuous\"", "type=\"telescopic\"", 1);
    let err = RobotModel::from_urdf_str(&xml, "base_link", "pusher_link").unwrap_err();
    assert!(matches!(err, SimError::UrdfParse(_)), "{err:?}");
}

#[test]
fn missing_link_is_an_error() {
    let xml = GEN3_URDF.replacen("<child link=\"forearm_link\"/>", "<child link=\"no_such_link\"/>", 1);
    let err = RobotModel::from_urdf_str(&xml, "base_link", "pusher_link").unwrap_err();
    assert!(matches!(err, SimError::MissingLink { ref link, .. } if link == "no_such_link"), "{err:?}");
    let err = RobotModel::from_urdf_str(GEN3_URDF, "base_link", "gripper").unwrap_err();
    assert!(matches!(err, SimError::MissingLink { .. }), "{err:?}");
}

#[test]
fn prismatic_joint_on_chain_is_unsupported() {
    let xml = GEN3_URDF.replacen("type=\"revolute\"", "type=\"prismatic\"", 1);
    let err = RobotModel::from_urdf_str(&xml, "base_link", "pusher_link").unwrap_err();
    assert!(matches!(err, SimError::UnsupportedJoint { .. }), "{err:?}");
}
