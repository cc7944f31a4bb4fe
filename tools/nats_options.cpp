#include "nats_options.hpp"

#include "stream/log.hpp"

namespace kinespec::tools {

NatsOptions parse_nats_options(cli::Args& args) {
  NatsOptions o;
  o.urls = args.value_or("nats", "");
  auto& c = o.credentials;
  c.nkey_file = args.value_or("nats-nkey", "");
  c.creds_file = args.value_or("nats-creds", "");
  c.user_file = args.value_or("nats-user-file", "");
  c.tls_ca = args.value_or("nats-tls-ca", "");
  c.tls_cert = args.value_or("nats-tls-cert", "");
  c.tls_key = args.value_or("nats-tls-key", "");
  const bool any = !c.nkey_file.empty() || !c.creds_file.empty() || !c.user_file.empty() || c.tls();
  if (o.urls.empty()) {
    if (any) throw cli::UsageError("the --nats-* credentials are for --nats URL");
    return o;
  }
  if (int(!c.nkey_file.empty()) + int(!c.creds_file.empty()) + int(!c.user_file.empty()) > 1)
    throw cli::UsageError("give one of --nats-nkey, --nats-creds, --nats-user-file");
  if (c.tls_cert.empty() != c.tls_key.empty())
    throw cli::UsageError("--nats-tls-cert and --nats-tls-key go together");
  if (stream::nats::redacted(o.urls) != o.urls)
    stream::log(stream::LogLevel::warn,
                "nats: the URL holds credentials, which `ps` shows every user of this "
                "machine: give --nats-user-file FILE instead");
  return o;
}

}  // namespace kinespec::tools
