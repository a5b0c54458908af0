"""bite_transfer_planner: comfort- and efficiency-aware bite-transfer planning (paper Sections III-IV)."""
