#pragma once
/// What pelletdemd and the client both need to know of an endpoint and its credentials.
#include <string>

namespace pelletdem::server::api {

/// Whether HOST:PORT names a loopback host: an IPv4 address in 127.0.0.0/8, ::1 (bracketed or
/// not), or the name localhost. The host is parsed as an address, so that a name such as
/// 127.example.com is not taken for one.
bool isLoopbackEndpoint(const std::string& hostPort);

/// The bearer token of a token file: its first line without trailing blanks / CR. Throws
/// std::runtime_error naming `option` and the path when the file cannot be read or the line is
/// empty.
std::string readBearerToken(const std::string& path, const std::string& option);

}  // namespace pelletdem::server::api
