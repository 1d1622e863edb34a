//! `modelDescription.xml` of the FMU, written from the variable table ([`crate::vars::VARS`]). The
//! committed `fmu/modelDescription.xml` is this text (a test checks it), and `make fmu` packs it.

use std::fmt::Write;

use crate::vars::{Causality, Kind, VARS};

/// The FMU's model identifier: the binary is `binaries/<platform>/dsas_assist.so`.
pub const MODEL_IDENTIFIER: &str = "dsas_assist";

/// The instantiation token; `fmi3InstantiateCoSimulation` refuses another. Change it with the variables.
pub const INSTANTIATION_TOKEN: &str = "{5f0c2a8e-7d1b-4c36-9e3a-d5a5e1c0f014}";

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The whole `modelDescription.xml`.
pub fn model_description() -> String {
    let mut x = String::new();
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="3.0" modelName="dsas-assist" instantiationToken="{INSTANTIATION_TOKEN}" description="Shared lateral steering assistance (dsas): each doStep evaluates the T-S PDC law once, through a dsas server's Step stream or in-process" generationTool="dsas-fmu {}" version="{}" variableNamingConvention="flat">"#,
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="false" canSerializeFMUState="false" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"/>"#
    );
    let mut units: Vec<&str> = VARS.iter().filter_map(|v| v.unit).collect();
    units.sort_unstable();
    units.dedup();
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in units {
        let _ = writeln!(x, r#"    <Unit name="{}"/>"#, escape(u));
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>"#
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for v in VARS {
        let tag = match v.kind {
            Kind::Float64 => "Float64",
            Kind::Int32 => "Int32",
            Kind::Boolean => "Boolean",
            Kind::String => "String",
        };
        let (causality, variability) = match (v.causality, v.kind) {
            (Causality::Independent, _) => ("independent", "continuous"),
            (Causality::Parameter, _) => ("parameter", "fixed"),
            (Causality::Input, _) => ("input", "continuous"),
            (Causality::Output, Kind::Float64) => ("output", "continuous"),
            (Causality::Output, _) => ("output", "discrete"),
        };
        let mut attrs = format!(
            r#"name="{}" valueReference="{}" causality="{causality}" variability="{variability}" description="{}""#,
            v.name,
            v.vr,
            escape(v.description)
        );
        if let Some(u) = v.unit {
            let _ = write!(attrs, r#" unit="{}""#, escape(u));
        }
        match (v.kind, v.start) {
            (Kind::String, Some(s)) => {
                let _ = writeln!(
                    x,
                    r#"    <String {attrs}><Start value="{}"/></String>"#,
                    escape(s)
                );
            }
            (_, Some(s)) => {
                let _ = writeln!(x, r#"    <{tag} {attrs} start="{}"/>"#, escape(s));
            }
            (_, None) => {
                let _ = writeln!(x, r#"    <{tag} {attrs}/>"#);
            }
        }
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let outputs: Vec<_> = VARS
        .iter()
        .filter(|v| v.causality == Causality::Output)
        .collect();
    for v in &outputs {
        let _ = writeln!(x, r#"    <Output valueReference="{}"/>"#, v.vr);
    }
    for v in &outputs {
        let _ = writeln!(x, r#"    <InitialUnknown valueReference="{}"/>"#, v.vr);
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_committed_model_description_is_the_generated_one() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/modelDescription.xml");
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        if committed != model_description() {
            if std::env::var_os("DSAS_WRITE_MODEL_DESCRIPTION").is_some() {
                std::fs::write(path, model_description()).unwrap();
            }
            panic!("{path} is stale: DSAS_WRITE_MODEL_DESCRIPTION=1 cargo test -p dsas-fmu rewrites it");
        }
    }

    #[test]
    fn model_description_parses_and_lists_every_variable_once() {
        let xml = model_description();
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let root = doc.root_element();
        assert_eq!(root.attribute("fmiVersion"), Some("3.0"));
        let vars: Vec<_> = root
            .descendants()
            .filter(|n| n.has_attribute("valueReference") && n.has_attribute("name"))
            .collect();
        assert_eq!(vars.len(), VARS.len());
        let mut vrs: Vec<_> = vars
            .iter()
            .map(|n| n.attribute("valueReference").unwrap())
            .collect();
        vrs.sort_unstable();
        vrs.dedup();
        assert_eq!(vrs.len(), VARS.len(), "value references are unique");
        let fault = vars
            .iter()
            .find(|n| n.attribute("name") == Some("fault_code"))
            .unwrap();
        assert_eq!(fault.tag_name().name(), "Int32");
        let cs = root
            .children()
            .find(|n| n.has_tag_name("CoSimulation"))
            .unwrap();
        assert_eq!(cs.attribute("modelIdentifier"), Some(MODEL_IDENTIFIER));
    }
}
