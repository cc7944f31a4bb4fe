#pragma once
/// \file nats_options.hpp
/// The options of every command that takes --nats: the servers and how this client proves who
/// it is to them (docs/nats.md, "Who may do what"). One parser and one help text, so that node,
/// record, replay, bridge, subscribe and dashboard take the same words.
#include <optional>
#include <string>

#include "cli.hpp"
#include "stream/nats.hpp"

namespace kinespec::tools {

struct NatsOptions {
  std::string urls;  ///< "" without --nats
  stream::nats::Credentials credentials;
};

/// --nats URL[,URL...] and the credential options (which need --nats). A URL holding a
/// password is taken, with a warning: `ps` shows it to every user of the machine.
NatsOptions parse_nats_options(cli::Args& args);

inline constexpr const char* kNatsCredentialsHelp =
    "  --nats-nkey FILE      this client's NKey seed (kinespec keygen --nats DIR; mode 600)\n"
    "  --nats-creds FILE     or a user credentials file (JWT and seed: servers in operator mode)\n"
    "  --nats-user-file FILE or USER:PASSWORD on the file's first line (mode 600; not in the\n"
    "                        URL, where `ps` shows it)\n"
    "  --nats-tls-ca FILE    the CA (PEM) the servers' certificates are checked against (TLS;\n"
    "                        also implied by tls:// URLs, then checked against the system's CAs)\n"
    "  --nats-tls-cert FILE --nats-tls-key FILE  this client's certificate and key (PEM), for\n"
    "                        servers that verify clients\n";

}  // namespace kinespec::tools
