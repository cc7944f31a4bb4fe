// kinespec keygen: keys for UDP datagram signatures and ZeroMQ CURVE (docs/security.md).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zmq.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>

#include "commands.hpp"
#include <algorithm>
#include <cctype>
#include <filesystem>
#include <vector>

#include "room/teach_gate.hpp"
#include "stream/atomic_file.hpp"
#include "stream/datagram_keys.hpp"
#include "stream/nkeys.hpp"
#include "stream/text.hpp"

namespace kinespec::tools {
const std::string kKeygenUsage =
    R"(usage: kinespec keygen --udp-key FILE NAME
       kinespec keygen --curve BASE
       kinespec keygen --teach-token FILE
       kinespec keygen --nats DIR [NAME...]

--udp-key FILE NAME  append a new random 32-byte key named NAME to the key file FILE (created
                     with mode 600). The node takes the whole file (--udp-key FILE: every
                     sender's key); give each sender a file with its own line only
                     (kinespec replay --udp-key).
--curve BASE         a ZeroMQ CURVE key pair: BASE.key (the secret key, mode 600) and BASE.pub
                     (the public key), 40 Z85 characters each. A node uses its BASE.key with
                     --curve-key; its clients need the node's BASE.pub (--curve-server) and a
                     pair of their own, whose .pub goes into the node's --curve-allow file.

--teach-token FILE   a new random teaching token for the dashboard's page (128 bits in hex,
                     mode 600; kinespec dashboard --control ... --teach-token-file FILE)

--nats DIR [NAME...] NATS user NKeys for the roles of docs/nats/roles.conf: DIR/NAME.nk (a
                     seed, mode 600) for each NAME (default: node reader recorder sender), a
                     NAME being its role, alone or followed by -WORD (sender-studio-b,
                     node-hall); then DIR/kinespec-users.conf, the servers' list of every
                     *.nk of DIR with its role's permissions (each sender may publish only
                     under its own name), which the shipped configurations include. Give each
                     program its own file: kinespec node --nats-nkey DIR/node.nk, replay
                     --nats-nkey DIR/sender.nk, subscribe --nats-nkey DIR/reader.nk.
                     Existing seeds are kept; delete one and run it again to revoke it.

Keys come from the kernel's random source (libsodium randombytes / libzmq). Neither file is
ever overwritten: --curve refuses an existing BASE.key, --teach-token an existing FILE.
)";

namespace {

void write_new(const std::string& path, const std::string& text, int flags, mode_t mode) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC | flags, mode);
  if (fd < 0) throw std::runtime_error(path + ": cannot create: " + std::strerror(errno));
  const bool ok = ::write(fd, text.data(), text.size()) == ssize_t(text.size());
  ::close(fd);
  if (!ok) throw std::runtime_error(path + ": cannot write: " + std::strerror(errno));
}

/// The role a key file's name gives it ("" if none): node, reader, recorder or sender, alone
/// or followed by '-' and more.
std::string role_of(const std::string& name) {
  for (const char* r : {"node", "reader", "recorder", "sender"})
    if (name == r || name.rfind(std::string(r) + "-", 0) == 0) return r;
  return "";
}

bool plain_name(const std::string& n) {
  if (n.empty() || n.size() > 64) return false;
  for (char c : n)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_') return false;
  return true;
}

/// keygen --nats DIR [NAME...]: the seeds asked for, then the users file of every seed in DIR.
int nats_keys(const std::string& dir, std::vector<std::string> names) {
  namespace fs = std::filesystem;
  if (names.empty()) names = {"node", "reader", "recorder", "sender"};
  for (const auto& n : names)
    if (!plain_name(n) || role_of(n).empty())
      throw cli::UsageError("'" + stream::printable(n) +
                            "' is no key name: a role (node, reader, recorder, sender), alone or "
                            "followed by -WORD (letters, digits, - and _)");
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": cannot create the folder");
  for (const auto& n : names) {
    const std::string path = (fs::path(dir) / (n + ".nk")).string();
    if (fs::exists(path)) continue;  // (kept: a seed in use stays valid)
    write_new(path, stream::nats::UserNKey::generate().seed_text() + "\n", O_EXCL, 0600);
    std::cerr << "keygen: " << path << " (a " << role_of(n) << ")\n";
  }
  std::vector<fs::path> seeds;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && e.path().extension() == ".nk" && !role_of(e.path().stem().string()).empty())
      seeds.push_back(e.path());
  std::sort(seeds.begin(), seeds.end());
  std::string users =
      "# Made by `kinespec keygen --nats` from the seeds (*.nk) of this folder: one user per seed,\n"
      "# with its role's permissions (roles.conf; a sender may publish under its own name only).\n"
      "# Included by the shipped configurations; made again by each keygen --nats.\n"
      "authorization {\n  include \"roles.conf\"\n  users: [\n";
  for (const auto& s : seeds) {
    const std::string name = s.stem().string(), role = role_of(name);
    const std::string pub = stream::nats::UserNKey::load(s.string()).public_key();
    std::string perms = role == "sender"
                            ? "{ publish: [\"kinespec.frames." + pub + ".*\", \"kinespec.p.*." + pub +
                                  ".*\"], subscribe: { deny: \">\" } }"
                        : role == "node"   ? "$KINESPEC_NODE"
                        : role == "reader" ? "$KINESPEC_READER"
                                           : "$KINESPEC_RECORDER";
    users += "    { nkey: \"" + pub + "\", permissions: " + perms + " }  # " + name + "\n";
    std::cerr << "keygen: " << name << " " << pub << "\n";
  }
  users += "  ]\n}\n";
  const std::string conf = (fs::path(dir) / "kinespec-users.conf").string();
  stream::write_file_atomically(conf, users, 0644);
  std::cerr << "keygen: " << conf << " lists " << seeds.size() << " users\n";
  return 0;
}

}  // namespace

int cmd_keygen(cli::Args& args) {
  const auto udp = args.value("udp-key");
  const auto curve = args.value("curve");
  const auto token = args.value("teach-token");
  const auto nats = args.value("nats");
  const auto names = args.positionals();
  args.finish();
  if (int(bool(udp)) + int(bool(curve)) + int(bool(token)) + int(bool(nats)) != 1)
    throw cli::UsageError(
        "give one of --udp-key FILE NAME, --curve BASE, --teach-token FILE, --nats DIR [NAME...]");
  if (nats) return nats_keys(*nats, names);
  if (token) {
    if (!names.empty()) throw cli::UsageError("--teach-token FILE takes no other argument");
    write_new(*token, room::TeachGate::make_token() + "\n", O_EXCL, 0600);
    std::cerr << "keygen: teaching token in " << *token << " (dashboard --teach-token-file)\n";
    return 0;
  }
  if (udp) {
    if (names.size() != 1) throw cli::UsageError("--udp-key FILE NAME: one NAME");
    const std::string& name = names[0];
    if (name.empty() || name.find_first_of(" \t#") != std::string::npos)
      throw cli::UsageError("the key NAME must be one word without '#'");
    if (::access(udp->c_str(), F_OK) == 0) {  // an existing file must stay valid
      const auto keys = stream::DatagramKeys::load(*udp);
      for (std::size_t i = 0; i < keys.size(); ++i)
        if (keys.name(i) == name)
          throw std::runtime_error(*udp + ": has a key named '" + name + "' already");
    }
    std::string line = stream::DatagramKeys::generate_line(name);
    if (std::ifstream in(*udp, std::ios::binary | std::ios::ate); in && in.tellg() > 0) {
      in.seekg(-1, std::ios::end);  // a file edited by hand may lack its last newline
      if (in.get() != '\n') line = "\n" + line;  // (not insert(): GCC 12 -Wrestrict, bug 105329)
    }
    write_new(*udp, line, O_APPEND, 0600);
    std::cerr << "keygen: key '" << name << "' added to " << *udp << "\n";
    return 0;
  }
  if (!names.empty()) throw cli::UsageError("--curve BASE takes no other argument");
  char pub[41], sec[41];
  if (zmq_curve_keypair(pub, sec) != 0)
    throw std::runtime_error("libzmq was built without CURVE support");
  write_new(*curve + ".key", std::string(sec) + "\n", O_EXCL, 0600);
  write_new(*curve + ".pub", std::string(pub) + "\n", O_TRUNC, 0644);
  std::cerr << "keygen: " << *curve << ".key (secret) and " << *curve << ".pub (public)\n";
  return 0;
}

}  // namespace kinespec::tools
