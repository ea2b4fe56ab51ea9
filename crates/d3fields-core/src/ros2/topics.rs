//! Which topics make a camera: discovery by topic name.
//!
//! By default the RealSense driver's layout: a camera named `/<cam>` has a
//! colour topic `/<cam>/color/image_raw` (`sensor_msgs/msg/Image`, or
//! `/<cam>/color/image_raw/compressed`, `CompressedImage`), a depth topic
//! `/<cam>/aligned_depth_to_color/image_raw` (else
//! `/<cam>/depth/image_rect_raw`) and `/<cam>/color/camera_info`. A colour
//! topic without a depth or camera-info topic is not a camera. Transforms
//! are on `/tf` and `/tf_static`.

/// The topics of one camera.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct CameraTopics {
    /// The name, e.g. `/cam_1` (the colour topic without its suffix).
    pub name: String,
    /// Colour images (`Image` or `CompressedImage`).
    pub color: String,
    /// Depth images (`Image`, `16UC1` or `32FC1`).
    pub depth: String,
    /// `CameraInfo` of the colour camera.
    pub info: String,
}

/// How cameras are found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicLayout {
    /// Colour topic suffixes, tried in order.
    pub color_suffixes: Vec<String>,
    /// Depth topic suffixes, tried in order.
    pub depth_suffixes: Vec<String>,
    /// The camera-info suffix.
    pub info_suffix: String,
    /// Dynamic transforms.
    pub tf: String,
    /// Static transforms.
    pub tf_static: String,
    /// Explicit cameras instead of discovery (when not empty).
    pub cameras: Vec<CameraTopics>,
}

impl Default for TopicLayout {
    fn default() -> Self {
        Self {
            color_suffixes: vec!["/color/image_raw".into(), "/color/image_raw/compressed".into()],
            depth_suffixes: vec!["/aligned_depth_to_color/image_raw".into(), "/depth/image_rect_raw".into()],
            info_suffix: "/color/camera_info".into(),
            tf: "/tf".into(),
            tf_static: "/tf_static".into(),
            cameras: Vec::new(),
        }
    }
}

impl TopicLayout {
    /// Whether a topic may belong to a camera or the tf tree (its messages
    /// are kept while reading).
    pub fn is_relevant(&self, topic: &str) -> bool {
        if topic == self.tf || topic == self.tf_static {
            return true;
        }
        if !self.cameras.is_empty() {
            return self.cameras.iter().any(|c| topic == c.color || topic == c.depth || topic == c.info);
        }
        self.color_suffixes.iter().chain(&self.depth_suffixes).any(|s| topic.ends_with(s.as_str()))
            || topic.ends_with(self.info_suffix.as_str())
    }

    /// The cameras among `topics`, sorted by name.
    ///
    /// ```
    /// use d3fields_core::ros2::topics::TopicLayout;
    /// let topics = ["/a/color/image_raw", "/a/depth/image_rect_raw", "/a/color/camera_info", "/b/color/image_raw"];
    /// let cams = TopicLayout::default().discover(topics.iter().copied());
    /// assert_eq!(cams.len(), 1); // /b has no depth and no camera_info
    /// assert_eq!((cams[0].name.as_str(), cams[0].depth.as_str()), ("/a", "/a/depth/image_rect_raw"));
    /// ```
    pub fn discover<'a>(&self, topics: impl IntoIterator<Item = &'a str>) -> Vec<CameraTopics> {
        if !self.cameras.is_empty() {
            return self.cameras.clone();
        }
        let topics: std::collections::BTreeSet<&str> = topics.into_iter().collect();
        let mut cams = Vec::new();
        for &topic in &topics {
            let Some(name) = self.color_suffixes.iter().find_map(|s| topic.strip_suffix(s.as_str())) else {
                continue;
            };
            if cams.iter().any(|c: &CameraTopics| c.name == name) {
                continue; // raw and compressed colour: the first suffix wins
            }
            let depth = self.depth_suffixes.iter().map(|s| format!("{name}{s}")).find(|t| topics.contains(t.as_str()));
            let info = format!("{name}{}", self.info_suffix);
            if let (Some(depth), true) = (depth, topics.contains(info.as_str())) {
                let color = self
                    .color_suffixes
                    .iter()
                    .map(|s| format!("{name}{s}"))
                    .find(|t| topics.contains(t.as_str()))
                    .unwrap_or_else(|| topic.to_string());
                cams.push(CameraTopics { name: name.to_string(), color, depth, info });
            }
        }
        cams.sort();
        cams
    }
}
