"""Signal conditioning: a read log (RawLog) put on the uniform grid the estimation works on."""
