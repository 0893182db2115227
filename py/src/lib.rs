pub fn placeholder_py() {}
