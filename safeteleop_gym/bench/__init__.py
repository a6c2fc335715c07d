"""`safeteleop bench`: collision statistics of shields under pilots across worlds and fault profiles."""
