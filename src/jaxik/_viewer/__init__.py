"""The interactive layer: a `Session` (an arm, a goal and a solver, stepped a frame at a
time; no drawing) and the viser `Viewer` that draws one. Imported on first use of
`jaxik.Session` / `jaxik.Viewer`, never with the package."""
