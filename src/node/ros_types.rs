//! ros2-client's view of our message types.

use crate::msgs::RosMessage;
use ros2_client::MessageTypeName;

include!(concat!(env!("OUT_DIR"), "/ros2_client_impls.rs"));

/// The ros2-client type name of a message (`pkg/msg/Type` -> package `pkg`, type `Type`),
/// from which it derives the DDS type name `pkg::msg::dds_::Type_`. For message types only:
/// a service's request and response are named through ros2-client's `ServiceTypeName`.
pub fn type_name<T: RosMessage>() -> MessageTypeName {
    let package = T::ROS_NAME.split('/').next().unwrap_or_default();
    let name = T::ROS_NAME.rsplit('/').next().unwrap_or_default();
    MessageTypeName::new(package, name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::map_scorer_msgs::ScoredMap;

    #[test]
    fn dds_type_names_agree_with_ros2_client() {
        let name = type_name::<ScoredMap>();
        assert_eq!(name.dds_msg_type(), ScoredMap::DDS_TYPE_NAME);
    }
}
