//! Bond graph structural analysis (placeholder: being written).

/// What `platoon fsm` asks for.
#[derive(Debug, Clone, Default)]
pub struct FsmRequest {
    /// A model file path or a shipped model name; `None` = the RobuCar wheel.
    pub model: Option<String>,
    pub json: bool,
    pub all_relations: bool,
    /// Sensors to add (what-if), in the model file's detector syntax.
    pub add_sensor: Vec<String>,
    /// Sensors to remove (what-if), by name.
    pub remove_sensor: Vec<String>,
}

/// Runs `platoon fsm`: returns the text (table or JSON) to print on stdout.
pub fn fsm_command(_req: &FsmRequest) -> crate::Result<String> {
    Err(crate::Error::Other("fsm: not implemented yet".into()))
}
