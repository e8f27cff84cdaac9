"""The methods (`methods`: presets, `solve`) and the default method's stages (`stages`)."""
