pub fn _placeholder() {}
pub mod arm;
