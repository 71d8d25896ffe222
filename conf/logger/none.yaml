# No logger (records are still written).
{}
