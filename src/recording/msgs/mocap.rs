//! mocap4r2_msgs (the MOCAP4ROS2 drivers' output, as released for Humble
//! and later): `RigidBodies`, one message per capture frame with every
//! tracked rigid body's pose by name. Only the layout: which body is
//! which is the caller's choice.

use super::*;

/// mocap4r2_msgs/Marker: one marker of a rigid body.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MocapMarker {
    /// How the marker is identified (`USE_NAME` 0, `USE_INDEX` 1, `USE_BOTH` 2).
    pub id_type: i8,
    /// Its index.
    pub marker_index: i32,
    /// Its name.
    pub marker_name: String,
    /// Its position.
    pub translation: Point,
}

impl Cdr for MocapMarker {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.u8(self.id_type as u8);
        w.i32(self.marker_index);
        w.string(&self.marker_name);
        self.translation.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(MocapMarker {
            id_type: r.u8("marker.id_type")? as i8,
            marker_index: r.i32("marker.marker_index")?,
            marker_name: r.string("marker.marker_name")?,
            translation: Point::read_cdr(r)?,
        })
    }
}

/// mocap4r2_msgs/RigidBody: a named body, its markers and its pose.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RigidBody {
    /// The body's name in the capture software.
    pub rigid_body_name: String,
    /// Its markers.
    pub markers: Vec<MocapMarker>,
    /// Its pose in the header's frame.
    pub pose: Pose,
}

impl Cdr for RigidBody {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.string(&self.rigid_body_name);
        w.seq_len(self.markers.len());
        for m in &self.markers {
            m.write_cdr(w);
        }
        self.pose.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let rigid_body_name = r.string("rigid_body.rigid_body_name")?;
        // A marker takes at least 1 + 4 + 4 + 24 bytes.
        let n = r.seq_len("rigid_body.markers", 33)?;
        let markers = (0..n)
            .map(|_| MocapMarker::read_cdr(r))
            .collect::<Result<_, _>>()?;
        Ok(RigidBody {
            rigid_body_name,
            markers,
            pose: Pose::read_cdr(r)?,
        })
    }
}

/// mocap4r2_msgs/RigidBodies: every rigid body of one capture frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RigidBodies {
    /// Stamp and the capture's world frame.
    pub header: Header,
    /// The capture system's frame counter.
    pub frame_number: u32,
    /// The bodies.
    pub rigidbodies: Vec<RigidBody>,
}

impl Cdr for RigidBodies {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.u32(self.frame_number);
        w.seq_len(self.rigidbodies.len());
        for b in &self.rigidbodies {
            b.write_cdr(w);
        }
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read_cdr(r)?;
        let frame_number = r.u32("frame_number")?;
        // A body takes at least 4 + 4 + 56 bytes.
        let n = r.seq_len("rigidbodies", 64)?;
        let rigidbodies = (0..n)
            .map(|_| RigidBody::read_cdr(r))
            .collect::<Result<_, _>>()?;
        Ok(RigidBodies {
            header,
            frame_number,
            rigidbodies,
        })
    }
}

impl RosMessage for RigidBodies {
    const TYPE: &'static str = "mocap4r2_msgs/msg/RigidBodies";
}
