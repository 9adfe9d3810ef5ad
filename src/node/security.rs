//! ROS 2 security (SROS2) as far as map_scorer goes: not supported yet, so the node never
//! pretends to be secured. rcl reads `ROS_SECURITY_ENABLE` (`true` turns security on) and
//! `ROS_SECURITY_STRATEGY` (`Enforce`: a node that cannot be secured refuses to start;
//! anything else, Permissive: it runs unsecured with a warning). The node does the same with
//! no security at all: Enforce refuses to start, Permissive warns.

/// What the environment's security settings mean for a node that cannot be secured:
/// `Ok(None)` security off, `Ok(Some(warning))` permissive (runs unsecured), `Err(why)`
/// enforced (must not start).
pub fn unsecured_start(var: impl Fn(&str) -> Option<String>) -> Result<Option<String>, String> {
    if var("ROS_SECURITY_ENABLE").as_deref() != Some("true") {
        return Ok(None);
    }
    let keystore = var("ROS_SECURITY_KEYSTORE").unwrap_or_default();
    let keystore = if keystore.is_empty() {
        String::new()
    } else {
        format!(" (keystore {keystore})")
    };
    if var("ROS_SECURITY_STRATEGY").as_deref() == Some("Enforce") {
        Err(format!(
            "ROS_SECURITY_ENABLE=true with ROS_SECURITY_STRATEGY=Enforce{keystore}: map_scorer \
             does not support DDS Security yet and will not run unsecured where security is \
             enforced (an rcl node that cannot be secured refuses to start too); unset \
             ROS_SECURITY_ENABLE, or use ROS_SECURITY_STRATEGY=Permissive to run it unsecured"
        ))
    } else {
        Ok(Some(format!(
            "ROS_SECURITY_ENABLE=true{keystore}: map_scorer does not support DDS Security yet; \
             running unsecured (ROS_SECURITY_STRATEGY is not Enforce)"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(pairs: &[(&str, &str)]) -> Result<Option<String>, String> {
        unsecured_start(|name| {
            pairs
                .iter()
                .find(|(k, _)| *k == name)
                .map(|(_, v)| v.to_string())
        })
    }

    #[test]
    fn enforce_refuses_permissive_warns_and_off_is_silent() {
        assert_eq!(with(&[]), Ok(None));
        assert_eq!(with(&[("ROS_SECURITY_ENABLE", "false")]), Ok(None));
        // rcl compares the values as they are: only "true" enables, only "Enforce" enforces.
        assert_eq!(with(&[("ROS_SECURITY_ENABLE", "TRUE")]), Ok(None));
        let e = with(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Enforce"),
            ("ROS_SECURITY_KEYSTORE", "/keys"),
        ])
        .unwrap_err();
        assert!(
            e.contains("Enforce") && e.contains("/keys") && e.contains("Permissive"),
            "{e}"
        );
        let w = with(&[
            ("ROS_SECURITY_ENABLE", "true"),
            ("ROS_SECURITY_STRATEGY", "Permissive"),
        ])
        .unwrap()
        .unwrap();
        assert!(w.contains("running unsecured"), "{w}");
        assert!(with(&[("ROS_SECURITY_ENABLE", "true")]).unwrap().is_some());
    }
}
