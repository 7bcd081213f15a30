"""Plant simulator node of the sccdc stack."""
