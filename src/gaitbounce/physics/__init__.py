"""The physics referee: TerminatorBot in MuJoCo on rigid ground or Bekker soil (docs/physics.md)."""
